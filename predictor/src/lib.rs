//! crossloop predictor
