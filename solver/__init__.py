"""microdisk solver: in-plane vibration of an elastic micro-ring in viscous compressible fluid."""
