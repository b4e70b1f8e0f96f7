/*
 * Startup for the STM32F411 (Cortex-M4F): vector table and Reset_Handler, in C.
 *
 * Vector table layout: ARMv7-M ARM (DDI 0403E) B1.5.3 for the 16 system entries, then
 * the 86 STM32F411 interrupt lines of RM0383 rev 3 section 10.2, table 37 (positions 0-85;
 * the reserved positions hold 0). Every handler is a weak alias of Default_Handler,
 * so a driver defines e.g. `void USART1_IRQHandler(void)` to take it over.
 *
 * Reset_Handler: enables the FPU (PM0214 section 4.6.1, CPACR: CP10/CP11 full access)
 * before any floating-point instruction runs, copies .data from flash, zeroes .bss, runs
 * the C/C++ init arrays (the link uses -nostartfiles), then calls main().
 */
#include <stddef.h>
#include <stdint.h>

int main(void);

/* Linker script symbols (stm32f411.ld). */
extern uint32_t _estack;
extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss;
extern void (*__preinit_array_start[])(void);
extern void (*__preinit_array_end[])(void);
extern void (*__init_array_start[])(void);
extern void (*__init_array_end[])(void);

void Reset_Handler(void);
void Default_Handler(void);

/* PM0214 section 4.6.1: Coprocessor access control register. */
#define SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)
#define CPACR_CP10_CP11_FULL (0xFu << 20)

#define WEAK_HANDLER(name) void name(void) __attribute__((weak, alias("Default_Handler")))

/* System exceptions */
WEAK_HANDLER(NMI_Handler);
WEAK_HANDLER(HardFault_Handler);
WEAK_HANDLER(MemManage_Handler);
WEAK_HANDLER(BusFault_Handler);
WEAK_HANDLER(UsageFault_Handler);
WEAK_HANDLER(SVC_Handler);
WEAK_HANDLER(DebugMon_Handler);
WEAK_HANDLER(PendSV_Handler);
WEAK_HANDLER(SysTick_Handler);

/* STM32F411 interrupts (RM0383 table 37) */
WEAK_HANDLER(WWDG_IRQHandler);
WEAK_HANDLER(PVD_IRQHandler);
WEAK_HANDLER(TAMP_STAMP_IRQHandler);
WEAK_HANDLER(RTC_WKUP_IRQHandler);
WEAK_HANDLER(FLASH_IRQHandler);
WEAK_HANDLER(RCC_IRQHandler);
WEAK_HANDLER(EXTI0_IRQHandler);
WEAK_HANDLER(EXTI1_IRQHandler);
WEAK_HANDLER(EXTI2_IRQHandler);
WEAK_HANDLER(EXTI3_IRQHandler);
WEAK_HANDLER(EXTI4_IRQHandler);
WEAK_HANDLER(DMA1_Stream0_IRQHandler);
WEAK_HANDLER(DMA1_Stream1_IRQHandler);
WEAK_HANDLER(DMA1_Stream2_IRQHandler);
WEAK_HANDLER(DMA1_Stream3_IRQHandler);
WEAK_HANDLER(DMA1_Stream4_IRQHandler);
WEAK_HANDLER(DMA1_Stream5_IRQHandler);
WEAK_HANDLER(DMA1_Stream6_IRQHandler);
WEAK_HANDLER(ADC_IRQHandler);
WEAK_HANDLER(EXTI9_5_IRQHandler);
WEAK_HANDLER(TIM1_BRK_TIM9_IRQHandler);
WEAK_HANDLER(TIM1_UP_TIM10_IRQHandler);
WEAK_HANDLER(TIM1_TRG_COM_TIM11_IRQHandler);
WEAK_HANDLER(TIM1_CC_IRQHandler);
WEAK_HANDLER(TIM2_IRQHandler);
WEAK_HANDLER(TIM3_IRQHandler);
WEAK_HANDLER(TIM4_IRQHandler);
WEAK_HANDLER(I2C1_EV_IRQHandler);
WEAK_HANDLER(I2C1_ER_IRQHandler);
WEAK_HANDLER(I2C2_EV_IRQHandler);
WEAK_HANDLER(I2C2_ER_IRQHandler);
WEAK_HANDLER(SPI1_IRQHandler);
WEAK_HANDLER(SPI2_IRQHandler);
WEAK_HANDLER(USART1_IRQHandler);
WEAK_HANDLER(USART2_IRQHandler);
WEAK_HANDLER(EXTI15_10_IRQHandler);
WEAK_HANDLER(RTC_Alarm_IRQHandler);
WEAK_HANDLER(OTG_FS_WKUP_IRQHandler);
WEAK_HANDLER(DMA1_Stream7_IRQHandler);
WEAK_HANDLER(SDIO_IRQHandler);
WEAK_HANDLER(TIM5_IRQHandler);
WEAK_HANDLER(SPI3_IRQHandler);
WEAK_HANDLER(DMA2_Stream0_IRQHandler);
WEAK_HANDLER(DMA2_Stream1_IRQHandler);
WEAK_HANDLER(DMA2_Stream2_IRQHandler);
WEAK_HANDLER(DMA2_Stream3_IRQHandler);
WEAK_HANDLER(DMA2_Stream4_IRQHandler);
WEAK_HANDLER(OTG_FS_IRQHandler);
WEAK_HANDLER(DMA2_Stream5_IRQHandler);
WEAK_HANDLER(DMA2_Stream6_IRQHandler);
WEAK_HANDLER(DMA2_Stream7_IRQHandler);
WEAK_HANDLER(USART6_IRQHandler);
WEAK_HANDLER(I2C3_EV_IRQHandler);
WEAK_HANDLER(I2C3_ER_IRQHandler);
WEAK_HANDLER(FPU_IRQHandler);
WEAK_HANDLER(SPI4_IRQHandler);
WEAK_HANDLER(SPI5_IRQHandler);

typedef void (*isr_t)(void);

#define STM32F411_IRQ_LINES 86u

struct vector_table {
    uint32_t *initial_sp;
    isr_t exceptions[15];
    isr_t irq[STM32F411_IRQ_LINES];
};

_Static_assert(sizeof(struct vector_table) == (16u + STM32F411_IRQ_LINES) * 4u,
               "vector table must be 102 words");

__attribute__((section(".isr_vector"), used))
const struct vector_table g_vector_table = {
    .initial_sp = &_estack,
    .exceptions = {
        Reset_Handler,
        NMI_Handler,
        HardFault_Handler,
        MemManage_Handler,
        BusFault_Handler,
        UsageFault_Handler,
        0, 0, 0, 0,
        SVC_Handler,
        DebugMon_Handler,
        0,
        PendSV_Handler,
        SysTick_Handler,
    },
    .irq = {
        [0] = WWDG_IRQHandler,
        [1] = PVD_IRQHandler,
        [2] = TAMP_STAMP_IRQHandler,
        [3] = RTC_WKUP_IRQHandler,
        [4] = FLASH_IRQHandler,
        [5] = RCC_IRQHandler,
        [6] = EXTI0_IRQHandler,
        [7] = EXTI1_IRQHandler,
        [8] = EXTI2_IRQHandler,
        [9] = EXTI3_IRQHandler,
        [10] = EXTI4_IRQHandler,
        [11] = DMA1_Stream0_IRQHandler,
        [12] = DMA1_Stream1_IRQHandler,
        [13] = DMA1_Stream2_IRQHandler,
        [14] = DMA1_Stream3_IRQHandler,
        [15] = DMA1_Stream4_IRQHandler,
        [16] = DMA1_Stream5_IRQHandler,
        [17] = DMA1_Stream6_IRQHandler,
        [18] = ADC_IRQHandler,
        [23] = EXTI9_5_IRQHandler,
        [24] = TIM1_BRK_TIM9_IRQHandler,
        [25] = TIM1_UP_TIM10_IRQHandler,
        [26] = TIM1_TRG_COM_TIM11_IRQHandler,
        [27] = TIM1_CC_IRQHandler,
        [28] = TIM2_IRQHandler,
        [29] = TIM3_IRQHandler,
        [30] = TIM4_IRQHandler,
        [31] = I2C1_EV_IRQHandler,
        [32] = I2C1_ER_IRQHandler,
        [33] = I2C2_EV_IRQHandler,
        [34] = I2C2_ER_IRQHandler,
        [35] = SPI1_IRQHandler,
        [36] = SPI2_IRQHandler,
        [37] = USART1_IRQHandler,
        [38] = USART2_IRQHandler,
        [40] = EXTI15_10_IRQHandler,
        [41] = RTC_Alarm_IRQHandler,
        [42] = OTG_FS_WKUP_IRQHandler,
        [47] = DMA1_Stream7_IRQHandler,
        [49] = SDIO_IRQHandler,
        [50] = TIM5_IRQHandler,
        [51] = SPI3_IRQHandler,
        [56] = DMA2_Stream0_IRQHandler,
        [57] = DMA2_Stream1_IRQHandler,
        [58] = DMA2_Stream2_IRQHandler,
        [59] = DMA2_Stream3_IRQHandler,
        [60] = DMA2_Stream4_IRQHandler,
        [67] = OTG_FS_IRQHandler,
        [68] = DMA2_Stream5_IRQHandler,
        [69] = DMA2_Stream6_IRQHandler,
        [70] = DMA2_Stream7_IRQHandler,
        [71] = USART6_IRQHandler,
        [72] = I2C3_EV_IRQHandler,
        [73] = I2C3_ER_IRQHandler,
        [81] = FPU_IRQHandler,
        [84] = SPI4_IRQHandler,
        [85] = SPI5_IRQHandler,
    },
};

void Reset_Handler(void)
{
    /* FPU on first: code after this point may be compiled with VFP instructions. */
    SCB_CPACR |= CPACR_CP10_CP11_FULL;
    __asm volatile("dsb\n\tisb" ::: "memory");

    const uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (uint32_t *dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0u;
    }

    const size_t n_pre = (size_t)(__preinit_array_end - __preinit_array_start);
    for (size_t i = 0; i < n_pre; i++) {
        __preinit_array_start[i]();
    }
    const size_t n_init = (size_t)(__init_array_end - __init_array_start);
    for (size_t i = 0; i < n_init; i++) {
        __init_array_start[i]();
    }

    (void)main();
    for (;;) {
        /* main() does not return on the board; if it does, stay here. */
    }
}

void Default_Handler(void)
{
    /* An interrupt without a handler: stop here so a debugger shows it (IPSR names it). */
    for (;;) {
    }
}
