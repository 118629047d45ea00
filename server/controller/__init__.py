"""The controller process (control loop, task, driver, live world) and the API process's link to it."""
