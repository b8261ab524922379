"""Classical planners: A*, OMPL sampling planners, APF and APF-RS."""
