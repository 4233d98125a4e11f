"""Icons, the style sheet and other files the app ships (read with importlib.resources)."""
