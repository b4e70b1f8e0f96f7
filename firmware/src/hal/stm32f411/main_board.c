/*
 * Board entry point for the STM32F411. It lives in the HAL (not in app/) so that the
 * portable application links into the host test programs and the emulator library,
 * which have main()s of their own.
 */
#include "pdfs/app.h"

int main(void)
{
    pdfs_app_init();
    for (;;) {
        pdfs_app_poll();
    }
}
