"""Learning: the torch classifier/regressor and the thresholded-SSI baseline."""
