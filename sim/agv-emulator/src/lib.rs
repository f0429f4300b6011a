//! transhumus-agv-emulator (under construction).
