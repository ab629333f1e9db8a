"""The meshcat viewer: the arm scene, self-contained HTML replays and the live viewer
(layer 6)."""
