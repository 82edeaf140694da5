"""Reading scenario files and writing results."""
