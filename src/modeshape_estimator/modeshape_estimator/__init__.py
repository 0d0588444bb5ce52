"""Drive-by bridge mode-shape estimation from one vehicle accelerometer."""
