"""The trapbench command line."""
