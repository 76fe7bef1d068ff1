"""Robot-side code that talks to the service over HTTP: it never imports ``app``."""
