"""The meshcat viewer (layer 6): the arm's scene, self-contained HTML replays and the live
viewer.

- :mod:`softmpc.viz.scene`: what is drawn (the arm as constant-curvature tubes, segment
  boundaries, the reference ghost, the tip's trace) and how it is framed;
- :mod:`softmpc.viz.trajectory`: a result's motion, validated and resampled to frames;
- :mod:`softmpc.viz.replay`: :func:`~softmpc.viz.replay.write_replay` and
  :func:`~softmpc.viz.replay.replay_html`, one HTML page that plays offline;
- :mod:`softmpc.viz.live`: :class:`~softmpc.viz.live.LiveViewer`, a meshcat server on
  127.0.0.1 owned by the viewer;
- :mod:`softmpc.viz.foxglove`: :class:`~softmpc.viz.foxglove.FoxgloveViewer`, Foxglove's
  WebSocket server on 127.0.0.1 streaming a run on the topics of softmpc's MCAP files.

Each module that draws imports meshcat itself; ``import softmpc`` and ``import softmpc.viz``
import no meshcat (nor foxglove-sdk).
"""
