//! transhumus-batch (under construction).
