//! `shockdic report`: results folders in, mesoscale statistics (`stats.json`), figures
//! (`figures/*.png`) and a readable `report.md` out.

pub mod plot;
