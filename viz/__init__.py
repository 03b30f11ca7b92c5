"""The browser app's parts: its sessions and status file, the live drawing of the world and plots,
and the one reliance on SolaraViz's internals. ``app.py`` (``solara run app.py``) is the page."""
