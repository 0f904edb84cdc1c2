//! Placeholder: filled by a later issue.
#![cfg_attr(not(any(test, feature = "std")), no_std)]
