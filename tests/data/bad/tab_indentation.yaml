time:
	dt: 0.1
