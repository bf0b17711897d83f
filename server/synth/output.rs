//! Writes a generated study to a folder.
