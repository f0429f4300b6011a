//! transhumus-uwb (under construction).
