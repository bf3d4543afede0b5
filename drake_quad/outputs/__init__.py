"""Outputs: the Meshcat recording, the plots, and atomic file writing.

  recording.py   Meshcat recording as one self-contained HTML file
  plots.py       the study's figures and more (matplotlib, no pyplot)
  files.py       atomic writes: temporary file, then rename
"""
