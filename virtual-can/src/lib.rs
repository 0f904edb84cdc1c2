//! In-memory CAN bus.
