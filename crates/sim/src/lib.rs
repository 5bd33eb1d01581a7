//! The workcell simulator: plant, contact, sensors, camera renderer, scenarios, runner.
//! Built in the simulator/controller issue.
