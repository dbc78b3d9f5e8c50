/* Start-up code that must run before main(): stop a watchdog left running by a
 * reboot, and paint the free RAM so hal_stack_free() can find the stack's
 * high-water mark. Both run before the C runtime sets up the stack, so the paint
 * loop is written in assembly and uses only r24, r25, r30 and r31. */
#include <avr/io.h>
#include <avr/wdt.h>

void boot_stop_watchdog(void) __attribute__((naked, used, section(".init3")));
void boot_paint_stack(void) __attribute__((naked, used, section(".init1")));

void boot_stop_watchdog(void)
{
    MCUSR = 0;
    wdt_disable();
}

void boot_paint_stack(void)
{
    __asm__ volatile("    ldi r30, lo8(_end)      \n"
                     "    ldi r31, hi8(_end)      \n"
                     "    ldi r24, 0xC5           \n" /* STACK_PAINT in hal_avr.cpp */
                     "    ldi r25, hi8(__stack)   \n"
                     "1:  st Z+, r24              \n"
                     "    cpi r30, lo8(__stack)   \n"
                     "    cpc r31, r25            \n"
                     "    brlo 1b                 \n"
                     "    breq 1b                 \n" ::
                         : "r24", "r25", "r30", "r31", "memory");
}
