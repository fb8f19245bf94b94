//! Python bindings of fourbar (filled by the Python issue).
