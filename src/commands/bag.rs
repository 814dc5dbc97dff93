//! `mmcgan bag ...`: rosbag2 bags.

use crate::cli::BagCommand;
use mmcgan::bag::BagReader;

pub fn run(c: BagCommand) -> anyhow::Result<()> {
    match c {
        BagCommand::Info { bag } => {
            let r = BagReader::open(&bag)?;
            // Read every message so a damaged file or a wrong count is reported here
            // rather than at replay.
            r.messages()?;
            print!("{}", r.info);
            Ok(())
        }
    }
}
