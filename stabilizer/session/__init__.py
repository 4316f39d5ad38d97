"""Recorded camera sessions (docs/design.md): session.json, the reader and the atomic writer,
the lossless video, CSV tables, the tags tracked through a session's video, and the MCAP
layout, export and import."""

from clikit.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "stabilizer.session.meta": ("read_meta", "SessionError", "SessionMeta"),
    "stabilizer.session.reader": ("read_session", "Session"),
    "stabilizer.session.writer": ("check_session_output", "record_frames", "SessionWriter"),
    "stabilizer.session.video": ("open_video_writer", "read_video"),
    "stabilizer.session.csv_table": ("format_csv", "read_csv", "write_csv"),
    "stabilizer.session.tag_track": ("recorded_errors", "ReplayError", "track_session",
                                     "tracker_for_session"),
    "stabilizer.session.mcap_export": ("export_session", "ExportSummary"),
    "stabilizer.session.mcap_import": ("is_mcap", "McapSession", "open_session",
                                       "read_mcap_session"),
})
