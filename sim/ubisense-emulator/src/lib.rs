//! transhumus-ubisense-emulator (under construction).
