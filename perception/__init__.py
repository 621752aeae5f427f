"""Camera images, Hough circles, the three-ring target and the hole in 3-D."""
