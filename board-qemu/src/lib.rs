//! Placeholder: filled by issue 3.
#![no_std]
