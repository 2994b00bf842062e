name: x
€‚ garbage
