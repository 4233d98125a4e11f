"""Session fixtures for calibrations estimated from rendered chessboards."""
