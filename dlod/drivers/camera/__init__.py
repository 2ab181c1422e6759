"""V4L2 camera: OpenCV capture in a worker process, newest-frame driver."""
