"""Outputs: the Meshcat recording, the plots, report.json, and atomic file writing.

  recording.py   Meshcat recording as one self-contained HTML file
  plots.py       the study's figures and more (matplotlib, no pyplot)
  report.py      report.json: plan, flight metrics, samples
  files.py       atomic writes: temporary file, then rename
"""
