//! Segmentation front end (being written).
