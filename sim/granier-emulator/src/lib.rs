//! transhumus-granier-emulator (under construction).
