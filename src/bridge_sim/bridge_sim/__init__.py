"""Vehicle-bridge interaction simulator for drive-by bridge identification."""
