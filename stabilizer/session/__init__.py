"""Recorded camera sessions (docs/design.md): session.json, the reader and the atomic writer,
the lossless video, CSV tables, the tags tracked through a session's video, and the MCAP
layout, export and import."""

from clikit.lazy import lazy_exports

_MODULES = {
    "stabilizer.session.meta": ("SessionError", "SessionMeta", "read_meta"),
    "stabilizer.session.reader": ("Session", "read_session"),
    "stabilizer.session.writer": ("SessionWriter", "check_session_output", "record_frames"),
    "stabilizer.session.video": ("open_video_writer", "read_video"),
    "stabilizer.session.csv_table": ("format_csv", "read_csv", "write_csv"),
    "stabilizer.session.tag_track": ("ReplayError", "recorded_errors", "track_session",
                                     "tracker_for_session"),
    "stabilizer.session.mcap_export": ("ExportSummary", "export_session"),
    "stabilizer.session.mcap_import": ("McapSession", "open_session", "read_mcap_session"),
}
"""module -> the public names it is the home of."""
_HOMES = {name: module for module, names in _MODULES.items() for name in names}
__all__ = sorted(_HOMES)
__getattr__, __dir__ = lazy_exports(__name__, _HOMES)
