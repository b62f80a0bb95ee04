"""What orchestrates the library for a command: an evaluation run (``evaluate``), the benchmark
suite (``benchmark``), sample renders (``samples``), the video pipeline (``video``)."""
