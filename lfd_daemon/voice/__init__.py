"""Voice keyword spotting: audio (WAV, microphone) or a transcript → VoiceEvents.

Entry point: `lfd_daemon.voice.stream.open_voice(spec, cfg, bundle_audio_path,
bundle_transcript_path, audio_offset_s)`.
"""
