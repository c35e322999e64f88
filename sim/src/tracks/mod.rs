//! AV2 motion-forecasting track logs (scenario parquet).
pub mod av2;
pub mod run;
