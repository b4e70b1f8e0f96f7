/*
 * Portable application entry points. The board's main() (hal/<board>/main_board.c) and
 * the emulator (host side, through libpdfs_fw.so) call these; the app never owns main().
 */
#ifndef PDFS_APP_H
#define PDFS_APP_H

#ifdef __cplusplus
extern "C" {
#endif

/* Bring the application up: called once after reset, before the first app_poll(). */
void app_init(void);

/* One pass of the main loop; returns promptly (no blocking waits). */
void app_poll(void);

#ifdef __cplusplus
}
#endif

#endif /* PDFS_APP_H */
