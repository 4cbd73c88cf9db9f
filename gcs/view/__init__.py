"""The operator view: a local web page of the swarm, live and over a finished run.

:mod:`.protocol` defines the messages; :mod:`.server` serves the page and pushes frames;
:mod:`.live` builds frames from a live run; :mod:`.replay` from a run folder;
:mod:`.operator` carries the page's commands to the vehicles. The page itself is
``static/`` (plain HTML, CSS and JavaScript on a canvas, no build step, nothing fetched
from outside the server).
"""
