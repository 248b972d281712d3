"""The asyncio shell of `lfd-daemon run` around the session core (`lfd_daemon.session`):
`live` (startup stack, task group, ordered shutdown), `workers` (the capture and Rerun
threads and their hand-off to the loop), `node` (Zenoh), `sinks` (Rerun streams)."""
