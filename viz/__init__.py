"""The browser app's parts: its sessions (``session``), the server's status file (``status``) and
memory (``memory``), the read-out's text (``readout``), the live drawing of the world and plots
(``live``), and the one reliance on SolaraViz's internals (``solara_adapter``). ``app.py``
(``solara run app.py``) is the page."""
