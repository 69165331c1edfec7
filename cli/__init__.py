"""dynid's command-line interface: thin click commands over `dynid.pipeline`."""
