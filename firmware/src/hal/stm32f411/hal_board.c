/*
 * Board HAL for the WeAct Black Pill STM32F411CE (hal.h): clocks, GPIO, microsecond time,
 * critical sections, LED, the three timer interrupts, servo PWM, watchdog and reset.
 * UART, I2C and flash are in their own files.
 *
 * Pins:  LED PC13 (active low) | USART1 TX PA9, RX PA10 (AF7) | I2C1 SCL PB6, SDA PB7 (AF4,
 *        open drain, external 4.7 k pull-ups on the sensor boards) | servos TIM3 CH1 PA6,
 *        CH2 PA7, CH3 PB0 (AF2).
 * Clocks: hal_clock.c (100 MHz from the crystal, or the HSI fallbacks); every prescaler here
 *        is computed from the tree read back from RCC (board.h), never assumed.
 * Timers (all counting 1 MHz from the APB1 timer clock, 100 MHz when the PLL runs):
 *        TIM5 32-bit free running: hal_time_us()
 *        TIM2 update 1 kHz        -> pdfs_app_isr_tick_1khz()    priority 1
 *        TIM3 PWM frame 50-333 Hz -> pdfs_app_isr_servo_frame()  priority 2 (update interrupt)
 *        TIM4 update 100 Hz       -> pdfs_app_isr_sample_100hz() priority 3 (does I2C)
 *        USART1                                              priority 0
 */
#include <stdbool.h>
#include <stdint.h>

#include "board.h"
#include "hal/hal.h"
#include "pdfs/app.h"
#include "stm32f411_regs.h"

#define WAIT_LOOPS 500000u /* bounded register waits (IWDG update: a few LSI periods) */

static volatile uint32_t g_ms;
static hal_reset_reason_t g_reset_reason;


/* ---- GPIO ---------------------------------------------------------------------------- */

enum { MODE_IN = 0, MODE_OUT = 1, MODE_AF = 2 };

static void pin_mode(uint32_t port, unsigned pin, unsigned mode, unsigned af, bool open_drain)
{
    GPIO_MODER(port) = (GPIO_MODER(port) & ~(3u << (2u * pin))) | (mode << (2u * pin));
    GPIO_OSPEEDR(port) |= 2u << (2u * pin); /* fast */
    if (open_drain) {
        GPIO_OTYPER(port) |= 1u << pin;
    } else {
        GPIO_OTYPER(port) &= ~(1u << pin);
    }
    if (mode == MODE_AF) {
        volatile uint32_t *afr = pin < 8u ? &GPIO_AFRL(port) : &GPIO_AFRH(port);
        const unsigned sh = 4u * (pin & 7u);
        *afr = (*afr & ~(0xFu << sh)) | ((uint32_t)af << sh);
    }
}

static void gpio_init(void)
{
    RCC_AHB1ENR |= RCC_AHB1ENR_GPIOA | RCC_AHB1ENR_GPIOB | RCC_AHB1ENR_GPIOC;
    GPIO_BSRR(GPIOC_BASE) = 1u << 13; /* LED off (active low) */
    pin_mode(GPIOC_BASE, 13, MODE_OUT, 0, false);
    pin_mode(GPIOA_BASE, 9, MODE_AF, 7, false);  /* USART1 TX */
    pin_mode(GPIOA_BASE, 10, MODE_AF, 7, false); /* USART1 RX */
    GPIO_PUPDR(GPIOA_BASE) = (GPIO_PUPDR(GPIOA_BASE) & ~(3u << 20)) | (1u << 20); /* RX pull-up */
    pin_mode(GPIOB_BASE, 6, MODE_AF, 4, true);   /* I2C1 SCL */
    pin_mode(GPIOB_BASE, 7, MODE_AF, 4, true);   /* I2C1 SDA */
    pin_mode(GPIOA_BASE, 6, MODE_AF, 2, false);  /* TIM3 CH1 */
    pin_mode(GPIOA_BASE, 7, MODE_AF, 2, false);  /* TIM3 CH2 */
    pin_mode(GPIOB_BASE, 0, MODE_AF, 2, false);  /* TIM3 CH3 */
}

const char *hal_board_name(void)
{
    return "blackpill_f411ce";
}

const char *hal_mcu_name(void)
{
    return "STM32F411CE";
}

void hal_led_set(bool on)
{
    GPIO_BSRR(GPIOC_BASE) = on ? (1u << (13u + 16u)) : (1u << 13);
}

/* ---- time and critical sections ------------------------------------------------------ */

uint32_t hal_time_us(void)
{
    return TIM_CNT(TIM5_BASE);
}

uint32_t hal_time_ms(void)
{
    return g_ms;
}

uint32_t hal_irq_save(void)
{
    uint32_t primask;
    __asm__ volatile("mrs %0, primask\n\tcpsid i" : "=r"(primask)::"memory");
    return primask;
}

void hal_irq_restore(uint32_t state)
{
    __asm__ volatile("msr primask, %0" ::"r"(state) : "memory");
}

/* ---- timers and PWM ------------------------------------------------------------------ */

static void nvic_enable(uint32_t irq, uint8_t priority)
{
    NVIC_IPR_BYTE(irq) = (uint8_t)(priority << 4); /* 4 priority bits on the STM32F4 */
    NVIC_ISER(irq / 32u) = 1u << (irq % 32u);
}

static void timer_periodic(uint32_t base, uint32_t period_us)
{
    TIM_CR1(base) = 0;
    TIM_PSC(base) = board_tim_apb1_hz() / 1000000u - 1u; /* 1 MHz */
    TIM_ARR(base) = period_us - 1u;
    TIM_EGR(base) = TIM_EGR_UG; /* load PSC / ARR */
    TIM_SR(base) = 0;
    TIM_DIER(base) = TIM_DIER_UIE;
}

int hal_pwm_set_rate(uint32_t hz)
{
    if (hz < HAL_SERVO_RATE_MIN_HZ || hz > HAL_SERVO_RATE_MAX_HZ) {
        return PDFS_E_ARG;
    }
    TIM_ARR(TIM3_BASE) = 1000000u / hz - 1u; /* ARPE: takes effect at the next frame */
    return 0;
}

void hal_pwm_set_us(unsigned channel, uint16_t pulse_us)
{
    const uint32_t period = TIM_ARR(TIM3_BASE) + 1u;
    const uint32_t v = pulse_us > period ? period : pulse_us; /* 0: output held low */
    switch (channel) {
    case 0:
        TIM_CCR1(TIM3_BASE) = v;
        break;
    case 1:
        TIM_CCR2(TIM3_BASE) = v;
        break;
    case 2:
        TIM_CCR3(TIM3_BASE) = v;
        break;
    default:
        break;
    }
}

static void pwm_init(uint32_t rate_hz)
{
    RCC_APB1ENR |= RCC_APB1ENR_TIM3;
    TIM_CR1(TIM3_BASE) = TIM_CR1_ARPE;
    TIM_PSC(TIM3_BASE) = board_tim_apb1_hz() / 1000000u - 1u;
    if (rate_hz < HAL_SERVO_RATE_MIN_HZ || rate_hz > HAL_SERVO_RATE_MAX_HZ) {
        rate_hz = HAL_SERVO_RATE_MIN_HZ;
    }
    TIM_ARR(TIM3_BASE) = 1000000u / rate_hz - 1u;
    /* PWM mode 1 with preload on CH1..CH3 (13.4.7, 13.4.8) */
    TIM_CCMR1(TIM3_BASE) = (TIM_OCM_PWM1 << 4) | TIM_OCPE | (TIM_OCM_PWM1 << 12) | (TIM_OCPE << 8);
    TIM_CCMR2(TIM3_BASE) = (TIM_OCM_PWM1 << 4) | TIM_OCPE;
    TIM_CCR1(TIM3_BASE) = 0;
    TIM_CCR2(TIM3_BASE) = 0;
    TIM_CCR3(TIM3_BASE) = 0;
    TIM_CCER(TIM3_BASE) = (1u << 0) | (1u << 4) | (1u << 8); /* CC1E, CC2E, CC3E */
    TIM_EGR(TIM3_BASE) = TIM_EGR_UG;
    TIM_SR(TIM3_BASE) = 0;
    TIM_DIER(TIM3_BASE) = TIM_DIER_UIE;
}

static void timers_init(uint32_t servo_rate_hz)
{
    RCC_APB1ENR |= RCC_APB1ENR_TIM2 | RCC_APB1ENR_TIM4 | RCC_APB1ENR_TIM5;
    /* TIM5: free-running microseconds */
    TIM_CR1(TIM5_BASE) = 0;
    TIM_PSC(TIM5_BASE) = board_tim_apb1_hz() / 1000000u - 1u;
    TIM_ARR(TIM5_BASE) = 0xFFFFFFFFu;
    TIM_EGR(TIM5_BASE) = TIM_EGR_UG;
    TIM_CNT(TIM5_BASE) = 0;
    TIM_CR1(TIM5_BASE) = TIM_CR1_CEN;
    timer_periodic(TIM2_BASE, 1000u);  /* 1 kHz */
    timer_periodic(TIM4_BASE, 10000u); /* 100 Hz */
    pwm_init(servo_rate_hz);
}

void TIM2_IRQHandler(void)
{
    TIM_SR(TIM2_BASE) = ~TIM_SR_UIF;
    g_ms++;
    pdfs_app_isr_tick_1khz();
}

void TIM3_IRQHandler(void)
{
    TIM_SR(TIM3_BASE) = ~TIM_SR_UIF;
    pdfs_app_isr_servo_frame();
}

void TIM4_IRQHandler(void)
{
    TIM_SR(TIM4_BASE) = ~TIM_SR_UIF;
    pdfs_app_isr_sample_100hz();
}

/* ---- watchdog and reset -------------------------------------------------------------- */

/* RCC_CSR reset flags (RM0383 6.3.21), most specific first. POR sets PINRSTF and BORRSTF as
 * well, and any reset pulses NRST, so PINRSTF alone means the pin. No flag at all (QEMU,
 * whose RCC reads 0, or flags cleared by a debugger) is unknown, not guessed, unless the
 * firmware itself asked for the reset (a mark in .noinit, hal_fault.c). A software reset
 * that follows a recorded fault is reported as the fault. */
static hal_reset_reason_t read_reset_flags(void)
{
    const uint32_t csr = RCC_CSR;
    RCC_CSR |= RCC_CSR_RMVF; /* clear for the next boot */
    if (csr & (RCC_CSR_IWDGRSTF | RCC_CSR_WWDGRSTF)) {
        return HAL_RESET_WATCHDOG;
    }
    if (csr & RCC_CSR_SFTRSTF) {
        return board_fault_pending() ? HAL_RESET_FAULT : HAL_RESET_SOFTWARE;
    }
    if (csr & RCC_CSR_PORRSTF) {
        return HAL_RESET_POWER_ON;
    }
    if (csr & RCC_CSR_BORRSTF) {
        return HAL_RESET_BROWN_OUT;
    }
    if (csr & RCC_CSR_PINRSTF) {
        return HAL_RESET_PIN;
    }
    if (board_fault_pending()) {
        return HAL_RESET_FAULT;
    }
    return board_sw_reset_requested() ? HAL_RESET_SOFTWARE : HAL_RESET_UNKNOWN;
}

hal_reset_reason_t hal_reset_reason(void)
{
    return g_reset_reason;
}

void hal_watchdog_start(uint32_t timeout_ms)
{
    /* LSI ~32 kHz / 64 = 500 Hz: 2 ms per count, 12-bit reload (16.3) */
    uint32_t reload = timeout_ms / 2u;
    if (reload > 0xFFFu) {
        reload = 0xFFFu;
    }
    if (reload == 0u) {
        reload = 1u;
    }
    IWDG_KR = IWDG_KEY_START;
    IWDG_KR = IWDG_KEY_ACCESS;
    IWDG_PR = 4u; /* /64 */
    IWDG_RLR = reload;
    for (uint32_t i = 0; i < WAIT_LOOPS && IWDG_SR != 0u; i++) {
    }
    IWDG_KR = IWDG_KEY_RELOAD;
}

void hal_watchdog_kick(void)
{
    IWDG_KR = IWDG_KEY_RELOAD;
}

void hal_system_reset(void)
{
    board_note_sw_reset();
    __asm__ volatile("dsb" ::: "memory");
    SCB_AIRCR = SCB_AIRCR_RESET;
    __asm__ volatile("dsb" ::: "memory");
    for (;;) {
    }
}

/* ---- init ---------------------------------------------------------------------------- */

void hal_init(uint32_t servo_rate_hz)
{
    (void)hal_irq_save();
    board_fault_init();
    g_reset_reason = read_reset_flags();
    board_clock_init();
    gpio_init();
    timers_init(servo_rate_hz);
    board_uart_init();
    board_i2c_init();
    nvic_enable(IRQN_USART1, 0);
    nvic_enable(IRQN_TIM2, 1);
    nvic_enable(IRQN_TIM3, 2);
    nvic_enable(IRQN_TIM4, 3);
    TIM_CR1(TIM2_BASE) |= TIM_CR1_CEN;
    TIM_CR1(TIM3_BASE) |= TIM_CR1_CEN;
    TIM_CR1(TIM4_BASE) |= TIM_CR1_CEN;
    hal_irq_restore(0); /* interrupts on: the handlers wait for pdfs_app_init (ready flag) */
}
