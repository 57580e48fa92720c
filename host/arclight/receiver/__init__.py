"""The receiver: captured rows -> chips -> frames -> luminaire IDs and location records."""
