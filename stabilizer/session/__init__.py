"""Recorded camera sessions (docs/design.md): session.json, the reader and the atomic writer,
the lossless video, CSV tables, the tags tracked through a session's video, and the MCAP
layout, export and import."""
