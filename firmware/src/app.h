/* app_: the firmware's application: boot, the main loop, and the switch over the
 * messages the link delivers (modes in mode_normal.cpp and mode_hil.cpp, parameters in
 * param_store.cpp). */
#ifndef APP_H
#define APP_H

#ifdef __cplusplus
extern "C" {
#endif

/* Boot: HAL, parameters from EEPROM, IMU, link; announce over STATUSTEXT. */
void app_setup(void);
/* One pass of the main loop: messages, due steps and telemetry, failsafes, idle sleep. */
void app_loop(void);

#ifdef __cplusplus
}
#endif

#endif
