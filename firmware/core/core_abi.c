/* core_abi.c - struct sizes and offsets for the host tests' ctypes mirrors.
 * Linked into the host library only (harmless elsewhere); lets the tests fail
 * loudly instead of reading garbage when a C struct changes.
 */
#include <stddef.h>
#include <stdint.h>
#include "balance.h"
#include "calibration.h"
#include "clock.h"

/* Size in bytes of the core struct named by which (0..15), 0 if unknown. */
uint16_t core_abi_sizeof(uint8_t which);

uint16_t core_abi_sizeof(uint8_t which)
{
    switch (which) {
    case 0: return sizeof(imu_raw_t);
    case 1: return sizeof(imu_si_t);
    case 2: return sizeof(kalman_params_t);
    case 3: return sizeof(kalman_state_t);
    case 4: return sizeof(enkf_t);
    case 5: return sizeof(pid_params_t);
    case 6: return sizeof(pid_state_t);
    case 7: return sizeof(params_t);
    case 8: return sizeof(balance_out_t);
    case 9: return sizeof(balance_t);
    case 10: return sizeof(params_info_t);
    case 11: return sizeof(rng_t);
    case 12: return sizeof(clock64_t);
    case 13: return sizeof(speed_hold_params_t);
    case 14: return sizeof(speed_hold_t);
    case 15: return sizeof(calibration_t);
    default: return 0;
    }
}
