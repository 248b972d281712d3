"""The performance benchmarks (`lfd-daemon bench`), one module per thing measured.

`AREAS` maps each `--only` area to its module; every module has `run_benchmarks()`. Modules
are imported only when their area runs, so an area's heavy libraries load only for it."""

AREAS = {
    "pipeline": "frame_stages",  # per-frame cost of each tracking stage
    "perception": "trackers",  # Hands beside Pose on a real clip
    "filtering": "filters",  # Kalman over 21 landmarks, orientation stage
    "segmentation": "segmenter",  # online segmentation per state and at release
    "skills": "dmp",  # DMP fit and rollout beside movement_primitives
    "robot": "sim_rate",  # sim steps per second
    "transport": "zenoh_latency",  # Zenoh round trip, target → state
    "voice": "spotting",  # keyword spotting real-time factor, latency, grid recall
    "process": "process_overhead",  # `process` beside a bare MediaPipe loop
    "live": "live_latency",  # capture → target → arm in a real-time replay
    "startup": "startup",  # daemon start to its first processed frame
}
