"""The live daemon behind `lfd-daemon run`: worker threads, the Zenoh node, the session files.

A thin shell around the pure stages: a camera reader and MediaPipe run in threads joined by a
size-1 latest-wins slot, keyword spotting in a thread of its own, and one loop that tracks,
learns, teleoperates and streams the run files of one session.
"""
