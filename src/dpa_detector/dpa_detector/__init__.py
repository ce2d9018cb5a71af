"""Task-change and flip detection on the sim's step stream, without being told the task."""
