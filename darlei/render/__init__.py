"""Pictures and films of creatures: the one part of darlei that draws (OpenGL through MuJoCo).

It may use the tasks and RL parts (a film plays a trained checkpoint); `darlei.analysis` never
imports it and reads only the files it writes (thumbnails, videos). `gl.py` picks the OpenGL
backend by trying what works, `offscreen.py` holds one GL context for many models,
`pictures.py` draws stills, `films.py` films checkpoints, `report_pictures.py` makes the
report's thumbnails and videos. Only this file and `gl.py` load without MuJoCo.
"""

from __future__ import annotations

from darlei.errors import DarleiError


class RenderError(DarleiError):
    """No OpenGL backend works here, or a picture or film cannot be written."""
